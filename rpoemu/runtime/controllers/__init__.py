"""Controllers as pure reset/step nodes. They import neither zenoh nor can nor canopen."""
