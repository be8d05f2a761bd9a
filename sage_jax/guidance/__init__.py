"""SAGE guidance: the Guide (the concept instance guidance follows), G_set, v*, the
concept reward, and the kinematic-constraint and alignment losses."""
