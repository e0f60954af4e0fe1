"""Pure, deterministic world model: scenarios, geometry, physics, camera."""
