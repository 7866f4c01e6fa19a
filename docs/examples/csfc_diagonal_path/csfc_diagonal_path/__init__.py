"""A csfc path strategy that cuts along the diagonals of the grid."""
