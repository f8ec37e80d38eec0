"""Independent reference models (other formalisms) used by the tests."""
