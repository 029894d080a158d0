"""What all models share: config, seeding, run folders, checkpoints, the epoch loop, tables and plots."""
