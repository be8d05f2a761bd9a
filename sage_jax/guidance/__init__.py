"""SAGE guidance: concept-derived rewards and the kinematic-constraint / alignment losses."""
