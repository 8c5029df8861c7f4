"""Runs ``ember.bench.soak`` (the benchmark's code lives in the package, so that
``ember bench`` runs it too): 1,000 frames with every path and effect, resident
memory and frame time plotted to benchmarks/results/soak.png."""

from ember.bench.soak import main

if __name__ == "__main__":
    main()
