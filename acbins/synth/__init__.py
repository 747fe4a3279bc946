"""Built-in objects and Acronym-style grasp folders (`acbins synth`)."""
