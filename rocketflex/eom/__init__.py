"""The coupled equations of motion: the signal layout, the contributions, the assembled model."""
