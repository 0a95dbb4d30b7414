# InfoMax-DAN (paper section 3.2.1): no RL; Q regresses the information gain of every
# action, computed counterfactually; act greedily on it.
agent: infomax
