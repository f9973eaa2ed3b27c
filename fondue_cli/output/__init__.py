"""What fondue writes for people and programs: plan files, summaries, plots."""
