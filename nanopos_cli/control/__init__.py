"""Controllers: pure decision logic.  They see errors and displacements, never a backend."""
