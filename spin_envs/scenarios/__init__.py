"""One module per scenario: the scenario logic and its env class with its docs page."""
