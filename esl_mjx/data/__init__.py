"""LASA demonstrations, training windows and normalisation, trajectory metrics, character images."""
