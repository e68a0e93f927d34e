# One cofinet-service per GPU node. Producers on the node reach it through the host's /dev/shm and
# /tmp/iceoryx2 (hostIPC plus a hostPath), so they must run on the same node with the same mounts.
apiVersion: apps/v1
kind: DaemonSet
metadata:
  name: cofinet-service
  labels: {app: cofinet-service}
spec:
  selector:
    matchLabels: {app: cofinet-service}
  template:
    metadata:
      labels: {app: cofinet-service}
    spec:
      hostIPC: true
      nodeSelector:
        nvidia.com/gpu.present: "true"
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: cofinet-service
          image: cofinet:latest
          args: ["--config", "/etc/cofinet/cofinet.toml"]
          env:
            - {name: COFINET_LOG, value: info}
            # Vulkan needs the driver's graphics capability besides compute.
            - {name: NVIDIA_DRIVER_CAPABILITIES, value: "compute,utility,graphics"}
          resources:
            limits:
              nvidia.com/gpu: 1
              memory: 16Gi
            requests:
              cpu: "2"
              memory: 4Gi
          volumeMounts:
            - {name: config, mountPath: /etc/cofinet, readOnly: true}
            - {name: weights, mountPath: /var/lib/cofinet, readOnly: true}
            - {name: iceoryx2, mountPath: /tmp/iceoryx2}
            - {name: shm, mountPath: /dev/shm}
          readinessProbe:
            exec:
              command: ["/usr/local/bin/cofinet-client", "--timeout", "2", "status"]
            periodSeconds: 10
          livenessProbe:
            exec:
              command: ["/usr/local/bin/cofinet-client", "--timeout", "5", "status"]
            periodSeconds: 20
            failureThreshold: 3
      volumes:
        - name: config
          configMap: {name: cofinet-config}
        - name: weights
          hostPath: {path: /var/lib/cofinet, type: DirectoryOrCreate}
        - name: iceoryx2
          hostPath: {path: /tmp/iceoryx2, type: DirectoryOrCreate}
        - name: shm
          hostPath: {path: /dev/shm, type: Directory}
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: cofinet-config
data:
  cofinet.toml: |
    engine = "model"
    # The embedded weights; for the official checkpoint put best_3dmatch.pth on the node's
    # /var/lib/cofinet and uncomment both lines.
    # weights = "/var/lib/cofinet/best_3dmatch.pth"
    # preset = "indoor_3dmatch"
    # auto takes the node's GPU (the image has the gpu feature and the Vulkan loader; the NVIDIA
    # container runtime mounts the driver's Vulkan ICD) and logs which device it picked.
    device = "auto"
    [limits]
    max_points = 500000
    max_clients = 64
    queue_depth = 16
