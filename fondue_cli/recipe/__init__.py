"""Recipes at run time: the world the simulation knows, the state machine, the sweep."""
