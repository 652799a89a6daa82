#!/usr/bin/env python3
"""Which functions of two object files have the same instructions.

   same_instructions.py OLD.o NEW.o [RENAMED_NAMESPACE]

Compares the disassembly (objdump -d) function by function, with addresses,
jump targets and the padding nops after a function left out and
RENAMED_NAMESPACE (default svodag_old) read as svodag, and prints the
functions whose instructions differ."""
import re
import subprocess
import sys


def functions(path, renamed):
    text = subprocess.run(["objdump", "-d", "-C", "--no-show-raw-insn", path], check=True, capture_output=True,
                          text=True).stdout
    if renamed:
        text = text.replace(renamed, "svodag")
    found, name = {}, None
    for line in text.splitlines():
        header = re.match(r"^[0-9a-f]+ <(.*)>:$", line)
        if header:
            name = header.group(1)
            found[name] = []
        elif name and "\t" in line:
            instruction = line.split("\t", 1)[1]
            # The target's whole name: a demangled template name holds '>' itself,
            # and a jump into a .cold part is named by whichever symbol lies nearest.
            found[name].append(re.sub(r"[0-9a-f]+ <.*>$", "<>", instruction.strip()))
    for body in found.values():  # padding to the next function's alignment
        while body and (body[-1].startswith(("nop", "data16", "cs nop", "xchg   %ax,%ax")) or body[-1] == "int3"):
            body.pop()
    return found


old, new = functions(sys.argv[1], sys.argv[3] if len(sys.argv) > 3 else "svodag_old"), functions(sys.argv[2], None)
common = [n for n in old if n in new]
differ = [n for n in common if old[n] != new[n]]
print(f"{len(common) - len(differ)} of {len(common)} functions in both have the same instructions; "
      f"{len(old) - len(common)} only in the old, {len(new) - len(common)} only in the new")
for n in differ:
    print(f"  differ ({len(old[n])} and {len(new[n])} instructions): {n[:160]}")
