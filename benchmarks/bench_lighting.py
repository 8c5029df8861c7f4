"""Runs ``ember.bench.lighting`` (the benchmark's code lives in the package, so
that ``ember bench`` runs it too); see its docstring for what it measures."""

from ember.bench.lighting import main

if __name__ == "__main__":
    main()
