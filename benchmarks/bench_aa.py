"""Runs ``ember.bench.aa`` (the benchmark's code lives in the package, so that
``ember bench aa`` runs it too); see its docstring for what it measures."""

from ember.bench.aa import main

if __name__ == "__main__":
    main()
