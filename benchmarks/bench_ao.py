"""Runs ``ember.bench.ao`` (the benchmark's code lives in the package, so that
``ember bench ao`` runs it too); see its docstring for what it measures."""

from ember.bench.ao import main

if __name__ == "__main__":
    main()
