#!/bin/bash
# harness.sh SVODAG IMAGE [DEPTH]: one-triangle OBJ whose map_Kd is IMAGE; prints
# rc<TAB>signal<TAB>wall<TAB>peakKB<TAB>stderr's last line
svodag=$1; img=$(readlink -f "$2"); depth=${3:-5}
d=$(mktemp -d /tmp/atex/run.XXXXXX)
cp /tmp/atex/m.obj "$d/m.obj"
printf 'newmtl t\nKd 1 1 1\nmap_Kd %s\n' "$img" > "$d/m.mtl"
( cd "$d"; ulimit -v 4000000; ulimit -c 0; /usr/bin/time -o time.txt -f '%e %M' timeout 60 "$svodag" build m.obj -o o.svdag --depth $depth --force --progress none --threads 1 > out.txt 2> err.txt; echo $? > rc.txt )
rc=$(cat "$d/rc.txt"); sig=0; [ "$rc" -gt 128 ] && sig=$((rc-128))
t=$(grep -v Command "$d/time.txt" | tail -1)
err=$(grep -v '^Command' "$d/err.txt" | tail -1 | cut -c1-300)
printf '%s\t%s\t%s\t%s\t%s\n' "$rc" "$sig" "${t% *}" "${t#* }" "$err"
rm -rf "$d"
