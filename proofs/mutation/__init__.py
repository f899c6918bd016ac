"""``make mutation``: cosmic-ray over shield/ against the proofs' drift tests (run.sh)."""
