"""An example rpoemu plugin (tests/test_plugins.py): what a lab's own package looks like."""
