"""The simulated Piper: a MuJoCo tabletop with the paper's four tasks and five test conditions."""
