"""textpnp server: settings, database, blob store, services, REST API, auth and the CLI root."""
