"""Lampe & Riedmiller: the Jaco cell, success prediction, NFQ short range, long range, combined."""
