"""Reinforcement learning: SAC, PPO and TRPO updaters, checkpoints, and the trained agent."""

from bida.rl.agent import load_agent, training_gamma, training_reward

__all__ = ["load_agent", "training_gamma", "training_reward"]
