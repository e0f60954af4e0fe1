"""The language of the system: messages, topics, encoding, the typed bus and MCAP logs."""
