//! Scenario and push files (SCENARIOS.md): schema, defaults and validation.
