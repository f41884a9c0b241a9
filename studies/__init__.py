"""Study definitions shipped with duavnet (TOML files beside this module)."""
