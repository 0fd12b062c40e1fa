"""Scenario files and maps (``docs/scenario-format.md``): the JSON Schema and the semantic
checks, the JSON <-> configuration table, ROS maps, the rule for ``eta`` on a map, the stated
limits on input and the safe reading and writing of files."""
