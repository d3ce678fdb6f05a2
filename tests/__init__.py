"""Test suite (a package so that tests/test_cli.py and tests/<sub>/test_cli.py can coexist)."""
