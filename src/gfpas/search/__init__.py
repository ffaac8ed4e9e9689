"""Architecture search from demonstrations: controller, reward, child cache and search loops."""
