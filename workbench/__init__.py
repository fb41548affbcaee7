"""Fiberbond workbench: CLI, pipelines, synthetic bonds, dataset studies and review renders."""
