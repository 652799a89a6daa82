#!/bin/bash
# summarize.sh OUT...: texfuzz's lines counted per base image (the folder of each case):
# read, refused (error), past the budget, killed by a signal (which), past 5 s, past 300 MB.
awk -F'\t' '
  { n = split($1, p, "/"); base = p[n - 1]; rss = $4; rc = $5
    total[base]++
    if ($2 != "sig=0") sig[base] = sig[base] " " $2
    else if (rc == 0) ok[base]++
    else if (rc == 2) budget[base]++
    else err[base]++
    if ($3 > 5) slow[base]++
    if (rss > 300000) big[base]++ }
  END { printf "%-28s %5s %5s %5s %5s %5s %5s  %s\n", "base", "cases", "read", "error", "budget", ">5s", ">300MB", "signals"
        for (b in total) printf "%-28s %5d %5d %5d %5d %5d %5d %s\n", b, total[b], ok[b], err[b], budget[b], slow[b], big[b], sig[b] }' "$@" | sort
