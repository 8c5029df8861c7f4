"""Runs ``ember.bench.post`` (the benchmark's code lives in the package, so that
``ember bench`` runs it too); see its docstring for what it measures."""

from ember.bench.post import main

if __name__ == "__main__":
    main()
