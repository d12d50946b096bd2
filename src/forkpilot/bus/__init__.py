"""Network variables: the schema of every message, the topic registry, node API, buses, logs."""
