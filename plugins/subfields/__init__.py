"""Built-in affordance subfields: target guidance, obstacle avoidance, avoid regions."""
