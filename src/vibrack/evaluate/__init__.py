"""The paper's evaluation (Tables 1, 2; Figures 12, 17) reproduced on simulated runs."""
