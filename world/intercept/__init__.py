"""The intercepting kind (Ch. 3-6): ε-/k-intercepting at a boundary segment and the siege ring."""
