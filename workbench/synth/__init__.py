"""A synthetic stand-in for the microscope platform, with exact ground truth."""
