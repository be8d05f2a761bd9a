"""Concept expert: structural head, concept classifier, adapter, dynamic head, geometry teacher."""
