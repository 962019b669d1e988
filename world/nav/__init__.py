"""The obstacle-navigation kind (Ch. 8-11): PESA, modified PESA, trapping, the force field."""
