"""Test suite of rta_ablation."""
