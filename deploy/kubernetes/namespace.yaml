# The namespace every other manifest here lives in.
apiVersion: v1
kind: Namespace
metadata:
  name: intercept
  labels:
    app.kubernetes.io/part-of: intercept-planner
    # Pods here must meet the "restricted" Pod Security Standard.
    pod-security.kubernetes.io/enforce: restricted
    pod-security.kubernetes.io/enforce-version: v1.33
