"""Stage backends: one interface (base.Stage), the simulator (sim), later serial."""
