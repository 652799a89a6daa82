# benchmarks: see bench/sizes
