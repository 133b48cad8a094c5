"""The secured bus: a lab's certificates (pki), the ACL generated from the key table (acl),
and the Zenoh configs that use both (tls). docs/security.md."""
