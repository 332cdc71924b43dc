"""Reading a scenario: TOML → overrides → frozen spec → checked against its world and plugins."""
