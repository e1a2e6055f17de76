# Benchmarks are scripts (bench/run-bench.sh) over drumsim's bench subcommands.
