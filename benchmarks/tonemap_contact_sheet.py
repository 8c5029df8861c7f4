"""Runs ``ember.bench.tonemap_sheet`` (the code lives in the package, so that
``ember bench`` runs it too); see its docstring for what it makes."""

from ember.bench.tonemap_sheet import main

if __name__ == "__main__":
    main()
