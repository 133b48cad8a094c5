"""The secured bus: a lab's certificates (pki), the ACL generated from the key table (acl),
and the Zenoh configs that use both (tls); deploy/README.md says how a lab brings it up."""
