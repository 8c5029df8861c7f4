"""Runs ``ember.bench.fog`` (the benchmark's code lives in the package, so that
``ember bench fog`` runs it too); see its docstring for what it measures."""

from ember.bench.fog import main

if __name__ == "__main__":
    main()
