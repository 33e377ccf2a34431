"""Configuration: experiment specs and stage profiles (closed pydantic models, read from YAML
with file/line/field errors) and their conversion to the physics models' parameters and limits."""
