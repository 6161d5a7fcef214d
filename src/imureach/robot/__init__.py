"""The robot side: a Franka Emika Panda that plans and re-plans a rendezvous with the person's
hand as target predictions arrive, the success-rate study, and the live planner process."""
