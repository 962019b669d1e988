"""The IGD kind (Ch. 7): the corridor search game."""
