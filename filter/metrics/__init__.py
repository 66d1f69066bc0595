"""Error metrics against a truth: the project's own and the BROAD benchmark's."""
